"""The MuJoCo world: the FR3 and Franka Hand, the paper's objects, and the fingertip
magnetometer and arm backends that read it."""
