"""Scores corpora with coco-caption (pycocoevalcap): PTBTokenizer, BLEU and METEOR 1.5.

Reads JSON on stdin: {"corpora": [{"name": str, "hyps": [str], "refs": [[str]]}]}
Writes JSON on stdout: {"results": [{"name", "bleu1", "bleu2", "meteor", "hyps_tok", "refs_tok"}]}
"""
import json
import sys

from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.meteor.meteor import Meteor
from pycocoevalcap.tokenizer.ptbtokenizer import PTBTokenizer


def main():
    request = json.load(sys.stdin)
    tokenizer = PTBTokenizer()
    meteor = Meteor()
    results = []
    for corpus in request["corpora"]:
        ids = [str(i) for i in range(len(corpus["hyps"]))]
        res = tokenizer.tokenize({i: [{"caption": h}] for i, h in zip(ids, corpus["hyps"])})
        gts = tokenizer.tokenize({i: [{"caption": r} for r in refs] for i, refs in zip(ids, corpus["refs"])})
        bleu, _ = Bleu(2).compute_score(gts, res, verbose=0)
        meteor_score, _ = meteor.compute_score(gts, res)
        results.append({
            "name": corpus["name"],
            "bleu1": bleu[0],
            "bleu2": bleu[1],
            "meteor": meteor_score,
            "hyps_tok": [res[i][0] for i in ids],
            "refs_tok": [gts[i] for i in ids],
        })
    json.dump({"results": results}, sys.stdout)


if __name__ == "__main__":
    main()
