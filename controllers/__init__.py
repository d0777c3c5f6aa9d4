"""Control laws of cocarry: numpy arrays and Pinocchio models in, numbers out. No MuJoCo here."""
