# The shipped policy's recipe from scratch, in one command (training/chain.py):
#   vsqp-train --config training/configs/shipped.chain.yaml --out runs/shipped
# Each stage resumes from the policy file the stage before exported, as the three commands
#   vsqp-train --config training/configs/crest.yaml --out runs/crest
#   vsqp-train --config training/configs/crest_tune.yaml --resume runs/crest/policy.npz --out runs/crest_tune
#   vsqp-train --config training/configs/crest_contact.yaml --resume runs/crest_tune/policy.npz --out runs/crest_contact
# do, and gives the same file. Only the last stage is evaluated (and trimmed): the first two
# are trained on, not shipped. runs/shipped/policy.npz is the product.
chain: [crest.yaml, crest_tune.yaml, crest_contact.yaml]
evaluate_stages: false
