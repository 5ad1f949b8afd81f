/* params.c - reference constants of MODEL.md section 5 and the stiffness rule. */
#include "bcs_kernels.h"

void bcs_params_set_stiffness(bcs_params *p, double E, double nu) {
  p->k0 = E / (2.0 * (1.0 + nu));       /* shear modulus */
  p->k1 = E / (3.0 * (1.0 - 2.0 * nu)); /* bulk modulus */
}

void bcs_params_reference(bcs_params *p) {
  p->rho_phys = 55051.26;
  p->c_max = 1.0e-4;
  /* mechanics: reference patient f = 0.30 -> E = 19 kPa, nu = 0.49 */
  bcs_params_set_stiffness(p, 19.0e-3, 0.49);
  p->kf = 0.015;
  p->k2 = 0.048;
  p->t_rho = 2.33548e-7;
  p->t_rho_c = 3.28571 * p->t_rho;
  p->K_t = 0.2;
  p->K_t_c = 1.0e-5;
  /* transport */
  p->d_rho_phi = 1582.3;
  p->d_rho_0 = 6.12e-5;
  p->D_c = 0.01208;
  p->d_rho_cyt = 0.0;
  p->K_rho_cyt = 1.0e-5;
  static const double vp[5] = {118.9, -521.57, 875.66, -655.0, 182.01};
  for (int i = 0; i < 5; i++) p->v_poly[i] = vp[i];
  p->D_sw_k = 500.0;
  p->D_sw_phi = 1.0;
  /* fibroblasts */
  p->p_rho = 9.00676e-4;
  p->p_rho_c = 0.015314;
  p->p_rho_e = p->p_rho / 2.0;
  p->K_rho_c = 1.0e-5;
  p->K_rho_rho = 550512.6;
  p->d_rho = 0.9 * p->p_rho;
  p->theta_e = 2.0;
  p->gamma_c = 5.0;
  /* cytokine */
  p->p_c_rho = 1.63484e-18;
  p->p_c_e = 5.44947e-18;
  p->K_c_c = 1.0;
  p->d_c = 0.01;
  /* collagen */
  p->p_phi = 3.63298e-8;
  p->p_phi_c = 3.63298e-8;
  p->p_phi_e = 3.63298e-8;
  p->K_phi_c = 1.0e-4;
  p->d_phi = 9.70e-4;
  p->d_phi_c = 8.80997e-5;
  /* defined so that phi = 1 is steady in healthy tissue (rho_phys, c = 0, H = 0) */
  p->K_phi_rho = p->rho_phys * p->p_phi / p->d_phi - 1.0;
  /* remodelling */
  p->tau_omega = 10.0 / (p->K_phi_rho + 1.0);
  p->tau_kappa = 1.0 / (p->K_phi_rho + 1.0);
  p->gamma_kappa = 5.0;
  p->tau_lp = 0.05;
  p->lp_lo = 0.95;
  p->lp_hi = 1.05;
  p->rho_wound = 0.0;
  p->phi_wound = 0.01;
}

/* Interim: harbin2023 (MODEL.md 5a) as the difference from the snapshot values above. */
void bcs_params_harbin2023(bcs_params *p) {
  bcs_params_reference(p);
  p->d_c = 0.005;
  p->p_phi = 1.4e-8;
  p->p_phi_c = 7.0e-8;
  p->p_phi_e = p->p_phi;
  p->d_phi = 3.7413e-4;
  p->d_phi_c = 8.80997e-6;
  p->K_phi_rho = p->rho_phys * p->p_phi / p->d_phi - 1.0;
  p->tau_omega = 10.0 / (p->K_phi_rho + 1.0);
  p->tau_kappa = 1.0 / (p->K_phi_rho + 1.0);
  p->rho_wound = 1000.0;
}
