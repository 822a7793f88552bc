# Google Benchmark programs arrive with the issues that name speed targets.
