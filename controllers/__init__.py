"""Local and global control: pure computation (numpy/scipy), no I/O, no clock of its own.

Sub-packages:
    local: frames, kinematic trees, inverse kinematics, trajectories and dynamics.
    esm: the Extended State Machine language, its engine and its checker.
"""
