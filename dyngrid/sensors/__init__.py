"""Laser sensor models: beam model with the Blake–Zisserman robust function, beam mixture, likelihood field."""
