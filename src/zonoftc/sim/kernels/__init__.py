"""The compiled engine's kernels (numba), a module per job: sensors, sets and detection,
the observer bank, the controller's decisions and observation, the plant, the monitor's step,
the loop; :mod:`.lanes` compiles them at each lane width of the observer bank."""
