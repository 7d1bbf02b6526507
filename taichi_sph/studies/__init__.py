"""The commands that run sets of cases: the seed's matrix (sweep), the error-against-cost study,
the stability hard cases, validate, and the benchmark.

- cases: the one case type and the one way of running a set of cases (cluster: on Dask or the
  local pool, with case_progress's progress line), as run files or as calls whose results are kept;
- sweep, study (its table: study_report), hard_cases, validate (its rows: validate_checks; the
  docs' blocks: validate_docs): the commands that make the runs;
- matrix_report and cushion_cases: the commands that read a set of run files, or solve the lumped
  cushion, against the seed's tables (their numbers are analysis/'s);
- bench and yardstick: the step's speed on this machine.
"""
