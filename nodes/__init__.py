"""ROS 2 nodes of nao_gpdm (installed as :mod:`nao_gpdm.nodes`); each module has ``main()``.

Thin rclpy adapters around the ROS-free core in :mod:`nao_gpdm`.
"""
