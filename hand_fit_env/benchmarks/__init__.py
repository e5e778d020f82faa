"""Benchmarks: search methods side by side (:mod:`~hand_fit_env.benchmarks.bench`: plan, run, summarise;
jobs, executors, statistics, reports and plots) and the objective's throughput
(:mod:`~hand_fit_env.benchmarks.speed`). The ``hand-fit bench`` and ``hand-fit speed`` commands
(:mod:`hand_fit_env.cli`) only parse their options and call these."""
