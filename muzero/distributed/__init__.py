"""Training beyond one machine: the Ray backend of `muzero train --backend ray` (ray_backend.py)
and what each of its roles asks of the cluster (resources.py, which needs no Ray)."""
