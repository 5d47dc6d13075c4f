"""Experiments: scenario files, the runner of ``mjnav run``, the glue to the learners,
and the reports."""
