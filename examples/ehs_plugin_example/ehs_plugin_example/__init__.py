"""An example plug-in package for ehs_adrc (see ../README.md)."""
