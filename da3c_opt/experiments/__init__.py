"""The paper's experiments E1-E5 as library functions (the `da3c sim` command is in cli/)."""
