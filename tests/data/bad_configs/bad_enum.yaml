ocean:
  spectrum:
    type: jonswapp
