# EDMD with control on fixed observables of xF (the classic Koopman baseline), closed form.
defaults:
  - edmdc_schema
  - _self_
name: edmdc
features: rbf
n_features: 100
bandwidth: 1.0
gamma: 0.9
ridge: 1.0e-8
