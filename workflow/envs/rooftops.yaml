# Software environment of every rule (for --software-deployment-method conda).
# Without conda the rules run in the active virtual environment (make setup).
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      # a plain (non-editable) install of this checkout: the rules run the code as installed,
      # presets, schemas and templates included (package data)
      - ../..
