"""The former name of :mod:`tb_explore.sim.pybullet_gateway`, kept until every importer uses
the new one."""

from tb_explore.sim.pybullet_gateway import captured, pybullet, report

__all__ = ["captured", "pybullet", "report"]
