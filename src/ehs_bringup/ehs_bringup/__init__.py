"""ehs_bringup: launch files, composed executables and the command-line tools of ehs_adrc."""
