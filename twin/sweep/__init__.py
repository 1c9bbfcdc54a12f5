"""`twin sweep`: many runs of one scenario with values varied, on a process pool or on Ray."""
