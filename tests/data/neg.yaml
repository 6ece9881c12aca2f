default:
  controller: {k_v: -1}
