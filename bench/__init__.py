"""selfcal benchmarks: accuracy against simulator truth, sensitivity, speed, the reference."""
