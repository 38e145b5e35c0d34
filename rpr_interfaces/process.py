"""The process contract of every rpr_arm executable: its exit codes (the runner reads them).

  0    success
  1    the run failed (a peer died, the simulation diverged, an assertion on the run failed)
  2    bad input: a command-line argument, a config file, or a parameter
  130  interrupted (Ctrl-C)
"""

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK"]
