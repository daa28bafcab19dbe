"""Stage 2, the arm: planar kinematics (eqs. 2, 6) and the MuJoCo model (models/)."""
