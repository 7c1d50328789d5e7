"""Data: datasets of runs on disk (plan, chunks, resume, manifest, checksums), the executors that generate them
(process pool, Dask), run metrics, and the registry of platforms runs come from.

May import: the top-level ``qbot_lab`` modules, :mod:`qbot_lab.sim` and :mod:`qbot_lab.cav`."""
