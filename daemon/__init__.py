"""The motiond process: configuration, start-up and shutdown, the control loop, the API and
the command-line tools.  It is the composition root: nothing imports it."""
