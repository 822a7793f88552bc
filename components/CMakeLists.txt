# Node executables (one folder per DDS process) arrive with the distributed-system issue.
