# The default model of the rl planner: three view-prior policies that decide together
# (the legal node of highest mean log-probability, each policy with its own recurrent
# state). Every member is a shipped model of its own; see README.md.
members:
  - dynamic-k20-view-prior-finetune        # the shipped policy fine-tuned with the prior (65.48 % on validation)
  - dynamic-k20-view-prior                 # the prior from the start (65.08 %)
  - dynamic-k20-150k-view-prior-finetune   # the prior fine-tuned from dynamic-k20-150k (65.26 %)
