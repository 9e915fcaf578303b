"""ehs_tools: the command-line tools of ./ehs - demo, experiment, compare, reproduce, batch,
convergence, feasibility, bench and docs."""
