"""Mission objectives the server checks from a run's record, the shipped mission templates,
and each student's results."""
