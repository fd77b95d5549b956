"""Training RSL-Net: the stage loop (budgets, checkpoints, validation) and the losses."""
