"""Unit tests of resonant_ctrl.identification."""
