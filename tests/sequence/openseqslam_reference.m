% How the expected values of seqslam_test.cc (EqualsTheOriginalMatlabCode*) were made: the
% original doContrastEnhancement.m and doFindMatches.m (OpenSLAM-org/openslam_openseqslam,
% matlab/) on the path, then in GNU Octave 7.3:
%   openseqslam_reference(30, 26, 10, 0.8, 1.2, 10, 10, 'defaults')
%   openseqslam_reference(30, 26, 5, 0.5, 1.5, 4, 4, 'odd')
% It prints, per 0-based query, the original's 1-based matched reference and ratio (NaN: none).
% Not run by the tests (they need no Octave).
function openseqslam_reference(m, n, ds, vmin, vmax, R, Rwindow, tag)
  % D is references x queries (OpenSeqSLAM's orientation); ours is its transpose.
  D = zeros(n, m, 'single');
  for q = 0:m-1
    for r = 0:n-1
      h = mod(q*7919 + r*104729 + q*r*31, 1009);
      v = h / 1009 + 1;
      if r == floor(4*q/5) + 2
        v = v - 0.8;
      end
      D(r+1, q+1) = v;
    end
  end
  params.savePath = '/tmp/oss';
  params.dataset(1).saveFile = 'a';
  params.dataset(2).saveFile = 'b';
  params.saveSuffix = tag;
  params.contrastEnhanced.load = 0; params.contrastEnhanced.save = 0;
  params.matching.load = 0; params.matching.save = 0;
  params.contrastEnhancement.R = R;
  params.matching.ds = ds; params.matching.vmin = vmin; params.matching.vmax = vmax;
  params.matching.vskip = 0.1; params.matching.Rwindow = Rwindow;
  results.D = D;
  results = doContrastEnhancement(results, params);
  results = doFindMatches(results, params);
  printf('CASE %s\n', tag);
  for q = 1:m
    printf('%d %.17g %.17g\n', q-1, results.matches(q,1), results.matches(q,2));
  end
  printf('DDMIN %.17g DD00 %.17g\n', min(min(results.DD)), results.DD(1,1));
end
