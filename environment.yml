# Conda environment for the whole study (users who prefer conda to the pip venv of README.md):
#   conda env create -f environment.yml && conda activate airpath && snakemake --cores 2
# The pinned versions of requirements.txt are the known-good set; conda installs Python and pip,
# pip installs the pins and the package itself (editable, with the test tools).
name: airpath
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r requirements.txt
      - -e .[test]
