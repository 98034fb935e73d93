train: {steps: 2}
train: {stepz: 3}
