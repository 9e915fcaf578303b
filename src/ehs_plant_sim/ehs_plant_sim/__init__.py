"""ehs_plant_sim: the simulated plant node (valve EHSS or pump EHA) for lockstep and real-time runs."""
