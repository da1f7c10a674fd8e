# conda alternative to requirements.txt: conda env create -f environment.yml && conda activate esd-kit
name: esd-kit
channels:
  - conda-forge
dependencies:
  - python=3.11
  - openjdk>=11          # METEOR and the PTB tokenizer (pycocoevalcap) run Java
  - pip
  - pip:
      - -r requirements.txt
