train:
  steps: 3
