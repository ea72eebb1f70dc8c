# No balance prior on the reference (the paper).
name: none
