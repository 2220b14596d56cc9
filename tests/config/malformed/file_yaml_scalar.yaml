# expect: a scenario must be a mapping
just a sentence, not sections
