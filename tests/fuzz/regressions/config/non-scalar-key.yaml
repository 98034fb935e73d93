train:
  ? [a, b]
  : 1
