# Conda users: `conda env create -f environment.yml && conda activate rlcourse && rlcourse lab`
# (or, in any environment, `python3 tools/setup.py`).
# The pip section must list exactly the dependencies of pyproject.toml (and its dev extra),
# installed with constraints.txt (the exact versions CI tested), and python must be the
# version CI tested; tests/test_packaging.py checks all three.
name: rlcourse
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - numpy>=1.26
      - torch>=2.2
      - gymnasium[toy-text,classic-control]>=1.4,<1.5
      - gymnasium-robotics>=1.4.2,<1.5
      - mujoco>=3.3,<3.12
      - matplotlib>=3.8
      - jupyterlab>=4.0
      - ipykernel>=6.0
      - nbformat>=5.9
      - tqdm>=4.66
      - ipywidgets>=8.0
      - tyro>=0.9
      - pytest>=8.0
      - nbval>=0.11
      - pytest-xdist>=3.5
      - playwright>=1.40
      - import-linter>=2.0
      - -c constraints.txt
      - -e .
