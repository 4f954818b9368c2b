"""The theories of the motor-clutch model, one module each, behind one contract
(:mod:`.base`); the registry that picks one by name is :mod:`mc_ros.core.theory`."""
