"""The robot-agnostic core: model, feet and contacts, dynamics, actuators, external forces."""
