"""The tools layer: the scenario (rpr_sim.tools.scenario), the in-process loop (core_loop), the runner
(rpr-run), the report (rpr-report), the experiments and the small command-line tools."""
