"""nao_gpdm: online motion modelling of the NAO humanoid with kernel PCA and GPDM.

The package root is the ROS-free core: it needs numpy and scipy only. ROS 2
adapters live in :mod:`nao_gpdm.nodes` and bag I/O in :mod:`nao_gpdm.bag`;
neither is imported from here.
"""

__version__ = "0.1.0"
