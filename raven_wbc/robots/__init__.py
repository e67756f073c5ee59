"""Robots: packages that build a :class:`~raven_wbc.core.model.RobotModel`.

* :mod:`raven_wbc.robots.legged`: any free-flyer Pinocchio model with named feet;
* :mod:`raven_wbc.robots.erd`: example-robot-data robots;
* one subpackage per robot with its own parameters and force models.
"""
