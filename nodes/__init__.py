"""ROS 2 nodes of nao_gpdm: :mod:`nao_gpdm.nodes` (``nao_gpdm/nodes`` links to this directory).

Thin rclpy adapters around the ROS-free core in :mod:`nao_gpdm`: each module declares its
parameters, hands them to the core's settings, builds publishers and subscriptions, and
has a ``main()`` that is :func:`nao_gpdm.nodes._main.run_node` (an executable each, see
setup.py's ``NODE_EXECUTABLES``).
"""

from nao_gpdm.parallel import prefer_one_blas_thread

# Before any node module imports numpy: the BLAS libraries read it at load.
prefer_one_blas_thread()
