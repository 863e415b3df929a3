# The paper's GPU solver: pip install -e ".[xlb]" (xlb 0.3.1, warp-lang 1.10.1, jax/jaxlib 0.10.1).
name: xlb
options: {}
