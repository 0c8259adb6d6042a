"""Symbolic (CasADi) kinematics and C code generation."""
