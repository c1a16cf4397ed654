import os

# Keep numerical libraries to the CI machine's size and make runs repeatable.
os.environ.setdefault("OMP_NUM_THREADS", "2")
