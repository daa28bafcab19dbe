"""The reference tip trajectories of Section V (eqs. 19-24) and a user's CSV path."""
