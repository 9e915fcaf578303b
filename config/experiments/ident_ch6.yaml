# Issue 19: does the identified model serve the model-based controller?  ESMOBC on the three Ch. 6 cases, the
# plant being the test set eha_ident_truth, with the true model, the identified one and the prior as its nominal
# model.  Done when the identified model's M_e is within 10 % of the true model's (docs/identification.md).
experiment:
  name: ident_ch6
  title: "ESMOBC on the Ch. 6 cases with the true, the identified and the prior nominal model"
  semantics: lockstep
  runs:
    - {label: a true model, scenario: scenarios/ident_ch6a_esmobc_truemodel.yaml}
    - {label: a identified, scenario: scenarios/ident_ch6a_esmobc_identified.yaml}
    - {label: a prior, scenario: scenarios/ident_ch6a_esmobc_prior.yaml}
    - {label: a identified + dead band, scenario: scenarios/ident_ch6a_esmobc_identified_dz.yaml}
    - {label: b true model, scenario: scenarios/ident_ch6b_esmobc_truemodel.yaml}
    - {label: b identified, scenario: scenarios/ident_ch6b_esmobc_identified.yaml}
    - {label: b prior, scenario: scenarios/ident_ch6b_esmobc_prior.yaml}
    - {label: c true model, scenario: scenarios/ident_ch6c_esmobc_truemodel.yaml}
    - {label: c identified, scenario: scenarios/ident_ch6c_esmobc_identified.yaml}
    - {label: c prior, scenario: scenarios/ident_ch6c_esmobc_prior.yaml}
