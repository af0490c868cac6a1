function [sys, info] = aris_load (file)
% ARIS_LOAD  Load an aris-ctrl linear model (.mat) as a named state-space object.
%
%   SYS = ARIS_LOAD (FILE) reads FILE, written by `aris-design linearize --out FILE.mat`
%   (or aris_ctrl.export.save_linear_model), and returns ss(A, B, C, D) with the file's
%   state, input and output names.  Units: ft, slug, lbf, s, rad (see INFO.units and
%   INFO.state_units, INFO.input_units, INFO.output_units).
%
%   [SYS, INFO] = ARIS_LOAD (FILE) also returns everything else in the file: the
%   operating point (x0, w0, stiffness, damping, dist_point, dist_frame), the state set
%   (coordinates), the model's name, file and SHA-256, reduced_mass, toolbox version.
%
%   Works in MATLAB (Control System Toolbox) and GNU Octave (pkg load control).
%
%   Example:
%     addpath (fullfile (<aris_ctrl package folder>, 'matlab'));
%     [G, info] = aris_load ('aris_linear.mat');
%     damp (G)

  if (nargin < 1 || ! ischar (file))
    error ('aris_load: FILE must be the name of a .mat file');
  end
  if (exist ('OCTAVE_VERSION', 'builtin'))
    pkg load control;
  end
  d = load (file);
  need = {'A', 'B', 'C', 'D', 'state_names', 'input_names', 'output_names'};
  for k = 1:numel (need)
    if (~ isfield (d, need{k}))
      error ('aris_load: %s has no field ''%s'': not an aris-ctrl linear model', file, need{k});
    end
  end
  sys = ss (d.A, d.B, d.C, d.D);
  sys = set (sys, 'StateName', cellcol (d.state_names), ...
                  'InputName', cellcol (d.input_names), ...
                  'OutputName', cellcol (d.output_names));
  if (isfield (d, 'model_name'))
    sys = set (sys, 'Name', char (d.model_name));
  end
  info = rmfield (d, {'A', 'B', 'C', 'D'});
end

function c = cellcol (names)
  % names as a column cell array of char row vectors
  if (ischar (names))
    c = cellstr (names);
  else
    c = cellfun (@(s) char (s), names(:), 'UniformOutput', false);
  end
end
