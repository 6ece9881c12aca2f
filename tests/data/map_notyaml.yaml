image: [a
