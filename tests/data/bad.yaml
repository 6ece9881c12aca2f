not yaml: [
